"""One module per table or figure of the paper, and the report that gathers them."""
