"""Choosing a python-can bus (python-can conventions), the local AF_UNIX bus plugin, the fault-injecting bus."""
