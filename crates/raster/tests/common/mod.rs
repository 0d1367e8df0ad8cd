pub mod fuzz_gen;
