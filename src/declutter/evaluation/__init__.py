"""declutter.evaluation"""
