"""Generated schemas and the project's copies of the Foxglove schemas, shipped as package data."""
