"""Live and recorded views of the rig in a browser, through rerun's bundled web viewer."""
