"""Thin Vulkan layer: context (instance, device, validation), memory, targets, pipelines, queries.

Every object here has one owner and an explicit close(); nothing relies on __del__.
"""
