"""Network parts: feature extractor, prediction heads, refinement and the iCFR loop."""
