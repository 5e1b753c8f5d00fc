"""Plant FMUs shaped like other tools export them (not like Berth's own), built in the test set-up."""
