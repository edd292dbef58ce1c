"""The Train page (Qt): a view over ``trainers.all.session.TrainSession``; never imports torch."""
