"""Device drivers: the Pioneer base, the Jaco arm, the PTU head and the RGB-D camera."""
