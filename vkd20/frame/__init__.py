"""The frame: its plan, its description (the frame planner), the uniform block, the SPIR-V variants, one
frame in flight, the bounded caches."""
