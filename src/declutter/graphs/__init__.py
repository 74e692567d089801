"""Scene graphs (accessibility and position), exact graph edit distance."""
