"""The report layer: JSON record, plots, HTML page, 3-D view, glTF scene."""
