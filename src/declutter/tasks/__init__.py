"""declutter.tasks"""
