"""declutter.agents.oracle"""
