"""declutter.cli"""
