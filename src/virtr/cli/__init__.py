"""The thin command line: parse -> config -> one library call -> save outputs + summary.json."""
