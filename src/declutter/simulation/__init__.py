"""declutter.simulation"""
