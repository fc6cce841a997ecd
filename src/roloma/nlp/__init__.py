"""Direct transcription of whole-body trajectory optimization (NLP Problems 1 and 3)."""
