"""Study-server logic as plain functions (routes stay thin; tests call these directly)."""
