"""Flight graph bring-up: scenarios, the launcher, and the bag recorder."""
