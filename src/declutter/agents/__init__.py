"""declutter.agents"""
