#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| mission::fuzzing::plan_file(mission::format::Format::Kml, data));
