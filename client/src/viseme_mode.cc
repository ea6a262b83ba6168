// Viseme mode over the live stream (issue 7): filled in by the viseme-mode work.
