"""The learners: batched networks, critic views, A2 perturbations, losses, the update round."""
