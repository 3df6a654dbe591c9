# pipeline tests (added below)
