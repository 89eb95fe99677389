"""Building and documenting the project's FMUs: model description, bundled Python, adapters."""
