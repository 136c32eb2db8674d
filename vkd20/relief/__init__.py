"""Relief planning: adaptive levels, the tessellator's counts, the draw lists, the relief mesh."""
