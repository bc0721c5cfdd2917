#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| reinbot_fuzz::run(reinbot_fuzz::request, data));
