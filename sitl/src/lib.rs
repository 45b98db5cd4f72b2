//! The simulated world a boat sails in: the seed's 5-DOF vessel, its
//! environment and sensors.
