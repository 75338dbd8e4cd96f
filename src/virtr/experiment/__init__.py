"""The paper's experiments end to end in the twin (world -> reconstruction -> teach -> map ->
repeats -> evaluation), resumable, with parallel repeats."""
