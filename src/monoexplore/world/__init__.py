"""The world as it truly is: room files, procedural textures, true floor plans.

Ground truth lives here. The autonomy stack (slam, fusion, control, explore) must never import
this package; import-linter enforces it.
"""
