"""The report (design §6): its sections, figures and rendering, built in one pass from records and study tables."""
