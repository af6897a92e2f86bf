//! Self-gravity: the slot for the tree walk, the softened short-range force with the kernel's
//! softening, the potential and the gravity timestep. Nothing is here yet and no scene can ask
//! for gravity; the evaluation (`evaluate.rs`) will call it as one stage after the density loop
//! and the force loop will add its acceleration, with the tree from `neighbours`.
