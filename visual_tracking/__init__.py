"""Visual trajectory tracking of a differential-drive robot seen by an overhead camera."""
