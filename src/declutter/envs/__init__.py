"""declutter.envs"""
