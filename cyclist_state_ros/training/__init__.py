"""Training of the wheel detector: data readers, augmentation, target encoding, loss, trainer."""
