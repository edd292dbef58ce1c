"""The Labeler page: a Qt view over ``labeler``'s Qt-free models (``LabelerWindow``)."""
