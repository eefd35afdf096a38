"""Configuration and security shared by the whole study server."""
