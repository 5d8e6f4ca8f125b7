# tests for fem (one binary per unit)
