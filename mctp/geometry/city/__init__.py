"""Cities: building footprints with heights, the georeference, presets, tiling and importers."""
