"""Controllers: geometric (chapter 5), LQR (chapter 7), adaptive, trajectory tracking and ripple cancelling (8-1)."""
