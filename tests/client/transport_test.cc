// transport_test: tests to come (issue work in progress).
