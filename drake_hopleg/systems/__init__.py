"""The paper's blocks as Drake-native symbolic systems (`symbolic_block.SymbolicBlock`): motor,
transmission, controller, reflex, and the GRF sensor; each block's equations once, as
`pydrake.symbolic` expressions that Drake evaluates in C++."""
