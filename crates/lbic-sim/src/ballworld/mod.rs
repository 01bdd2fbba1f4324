//! The simulated ball world: flight truth, contacts, launcher, vision.
