"""Protocol emulators: the simulator on the wall clock behind a real drone's protocol (issue 15)."""
