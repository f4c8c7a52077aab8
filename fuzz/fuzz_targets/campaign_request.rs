#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| spall::fuzz::Target::CampaignRequest.check(data));
