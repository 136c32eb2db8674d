"""What the docs are made of, drawn from the code and the studies: figures, diagrams, the mistakes gallery, the
tessellation sheet and the generated pages (docs/src -> docs)."""
