// viseme_mode_test: tests to come (issue work in progress).
