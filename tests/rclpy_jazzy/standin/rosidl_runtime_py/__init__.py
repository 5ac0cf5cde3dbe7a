"""rosidl_runtime_py (the parts hato uses)."""
