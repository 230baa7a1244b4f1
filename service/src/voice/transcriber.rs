//! The speech recogniser: Whisper (whisper.cpp through `whisper-rs`) turning a spoken request
//! into text (thesis 8.5.2: participants asked to instruct the robot by speech).
//!
//! The model is loaded once; the [`Transcriber`] is then shared by all requests (`Send + Sync`).
//! It holds one whisper.cpp decoding state behind a mutex, so concurrent requests take turns:
//! on a small machine two transcriptions at once would each run at half speed anyway, and one
//! state avoids allocating its buffers (tens of MB) for every request.
//!
//! Decoding is greedy, English, without timestamps or temperature fallback, so the same audio
//! always gives the same text.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::error::VoiceError;
use super::limits::Limits;
use super::resample::{WHISPER_SAMPLE_RATE, to_whisper_rate};
use super::wav::{Audio, decode_wav, read_wav_file};

/// Where `scripts/setup_voice.sh` puts the model, relative to the repository root.
pub const DEFAULT_MODEL_PATH: &str = ".models/whisper/ggml-tiny.en.bin";

/// Environment variable that overrides [`DEFAULT_MODEL_PATH`].
pub const MODEL_PATH_ENV: &str = "HANDOVER_WHISPER_MODEL";

/// The magic number at the start of a ggml Whisper model file ("ggml", little-endian).
const GGML_MAGIC: u32 = 0x6767_6d6c;

/// whisper.cpp returns no text at all for less than one second of audio, so shorter requests
/// ("stop") are padded with silence to this many samples (1.5 s at 16 kHz, lead-in included).
const MIN_SAMPLES: usize = 24_000;

/// Samples in one Whisper window (30 s at 16 kHz).
const WINDOW_SAMPLES: usize = 480_000;

/// Silence put before every request (0.5 s at 16 kHz). Whisper learnt from recordings in which
/// speech rarely starts at the first sample; a request clipped tight at the start (push-to-talk,
/// synthetic speech) has its first words misheard noticeably more often without it (on the
/// corpus of `tests/voice_corpus.rs`, with the vocabulary prompt: word error rate 0.19 without
/// the lead-in, 0.10 with it).
const LEAD_IN_SAMPLES: usize = 8_000;

/// The item names of the robot's catalogue as a decoding prompt (see
/// [`TranscriberOptions::initial_prompt`]): "Bring me the water bottle, the pill bottle, ... or
/// the pen. Stop. Cancel." Class names may use underscores (`remote_control`).
///
/// Tiny Whisper mishears uncommon item words ("pill bottle" as "bill bottle", "cup" as "curb");
/// seeing them in the prompt makes it spell what the robot can actually fetch.
pub fn vocabulary_prompt<S: AsRef<str>>(item_classes: &[S]) -> String {
    let names: Vec<String> = item_classes
        .iter()
        .map(|c| c.as_ref().trim().replace('_', " "))
        .filter(|c| !c.is_empty())
        .collect();
    match names.as_slice() {
        [] => "Stop. Cancel.".to_string(),
        [one] => format!("Bring me the {one}. Stop. Cancel."),
        [rest @ .., last] => {
            let listed: Vec<String> = rest.iter().map(|n| format!("the {n}")).collect();
            format!("Bring me {} or the {last}. Stop. Cancel.", listed.join(", "))
        }
    }
}

/// The model path to use: `$HANDOVER_WHISPER_MODEL` when set and not empty, else
/// [`DEFAULT_MODEL_PATH`] in the working folder or, when it is not there, in the project folder
/// this binary was built from (so the tools work from any folder of a checkout).
pub fn default_model_path() -> PathBuf {
    match std::env::var_os(MODEL_PATH_ENV) {
        Some(path) if !path.is_empty() => PathBuf::from(path),
        _ => {
            let here = PathBuf::from(DEFAULT_MODEL_PATH);
            let in_project = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(DEFAULT_MODEL_PATH);
            if !here.exists() && in_project.exists() { in_project } else { here }
        }
    }
}

/// How a [`Transcriber`] decodes.
#[derive(Debug, Clone, PartialEq)]
pub struct TranscriberOptions {
    /// CPU threads whisper.cpp uses per transcription.
    pub threads: usize,
    /// Limits applied to every request.
    pub limits: Limits,
    /// Text the decoder sees as if it had been said before the request, to bias spelling towards
    /// the robot's vocabulary; [`vocabulary_prompt`] makes one from the item catalogue. None by
    /// default.
    pub initial_prompt: Option<String>,
    /// Run the encoder over the request's length (plus a margin) instead of a full 30 s window.
    /// Whisper pads every input to 30 s, so for a 3 s request this cuts the encoder's work about
    /// tenfold. On by default.
    pub fit_audio_context: bool,
}

impl Default for TranscriberOptions {
    /// Half the machine's cores (1 to 4 threads): whisper.cpp's worker threads wait for each
    /// other by spinning, so when the cores are also busy with other work (perception, a build)
    /// a thread per core runs several times slower than one thread. On a 2-core machine: 1.
    fn default() -> Self {
        let cores = std::thread::available_parallelism().map_or(2, usize::from);
        Self {
            threads: (cores / 2).clamp(1, 4),
            limits: Limits::default(),
            initial_prompt: None,
            fit_audio_context: true,
        }
    }
}

/// What was heard, and how long it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Transcript {
    /// The words, trimmed, without Whisper's non-speech markers such as `[BLANK_AUDIO]`.
    pub text: String,
    /// Length of the audio, in seconds.
    pub audio_seconds: f32,
    /// Time spent resampling and recognising (not decoding the WAV).
    pub elapsed: Duration,
}

impl Transcript {
    /// Processing time divided by audio duration (below 1 is faster than real time).
    pub fn real_time_factor(&self) -> f64 {
        if self.audio_seconds <= 0.0 {
            return 0.0;
        }
        self.elapsed.as_secs_f64() / f64::from(self.audio_seconds)
    }
}

/// A loaded Whisper model, ready to transcribe requests. See the module documentation.
pub struct Transcriber {
    model_path: PathBuf,
    options: TranscriberOptions,
    #[cfg(feature = "voice")]
    engine: engine::Engine,
}

impl std::fmt::Debug for Transcriber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Transcriber").field("model_path", &self.model_path).field("options", &self.options).finish()
    }
}

impl Transcriber {
    /// Loads the ggml Whisper model at `model_path` with default options.
    ///
    /// Errors: [`VoiceError::ModelMissing`] when there is no such file (the server then runs with
    /// voice disabled), [`VoiceError::ModelInvalid`] when whisper.cpp cannot load it, and
    /// [`VoiceError::Disabled`] in a build without the `voice` feature.
    pub fn load(model_path: &Path) -> Result<Self, VoiceError> {
        Self::load_with(model_path, TranscriberOptions::default())
    }

    /// Loads the model with the given options.
    pub fn load_with(model_path: &Path, options: TranscriberOptions) -> Result<Self, VoiceError> {
        #[cfg(feature = "voice")]
        {
            check_model_file(model_path)?;
            let engine = engine::Engine::load(model_path)?;
            Ok(Self { model_path: model_path.to_path_buf(), options, engine })
        }
        #[cfg(not(feature = "voice"))]
        {
            let _ = (model_path, options);
            Err(VoiceError::Disabled)
        }
    }

    /// The model file this transcriber loaded.
    pub fn model_path(&self) -> &Path {
        &self.model_path
    }

    /// The options it decodes with.
    pub fn options(&self) -> &TranscriberOptions {
        &self.options
    }

    /// Transcribes a WAV upload: size, format, duration and loudness checks, resampling to
    /// 16 kHz, then recognition.
    pub fn transcribe_wav(&self, bytes: &[u8]) -> Result<Transcript, VoiceError> {
        let audio = decode_wav(bytes, &self.options.limits)?;
        self.transcribe_audio(&audio)
    }

    /// Transcribes a WAV file (see [`Transcriber::transcribe_wav`]).
    pub fn transcribe_file(&self, path: &Path) -> Result<Transcript, VoiceError> {
        let audio = read_wav_file(path, &self.options.limits)?;
        self.transcribe_audio(&audio)
    }

    /// Transcribes decoded mono audio at any supported rate.
    pub fn transcribe_audio(&self, audio: &Audio) -> Result<Transcript, VoiceError> {
        let limits = &self.options.limits;
        limits.check_duration(audio.samples.len() as u64, audio.sample_rate)?;
        limits.check_speech_level(&audio.samples, audio.sample_rate)?;
        let start = Instant::now();
        let samples = to_whisper_rate(&audio.samples, audio.sample_rate)?;
        self.recognise(&samples, audio.duration_seconds(), start)
    }

    /// Transcribes mono `f32` samples at 16 kHz, after the duration and loudness checks.
    pub fn transcribe(&self, samples_16k: &[f32]) -> Result<Transcript, VoiceError> {
        let limits = &self.options.limits;
        limits.check_duration(samples_16k.len() as u64, WHISPER_SAMPLE_RATE)?;
        limits.check_speech_level(samples_16k, WHISPER_SAMPLE_RATE)?;
        let seconds = super::limits::duration_seconds(samples_16k.len() as u64, WHISPER_SAMPLE_RATE);
        self.recognise(samples_16k, seconds, Instant::now())
    }

    fn recognise(&self, samples_16k: &[f32], audio_seconds: f32, start: Instant) -> Result<Transcript, VoiceError> {
        // Lead-in and request together stay within one 30 s window; beyond it whisper.cpp would
        // decode a second window for the few samples left over.
        let speech = &samples_16k[..samples_16k.len().min(WINDOW_SAMPLES)];
        let lead_in = LEAD_IN_SAMPLES.min(WINDOW_SAMPLES - speech.len());
        let mut samples = Vec::with_capacity((speech.len() + lead_in).max(MIN_SAMPLES));
        samples.resize(lead_in, 0.0);
        samples.extend_from_slice(speech);
        if samples.len() < MIN_SAMPLES {
            samples.resize(MIN_SAMPLES, 0.0);
        }
        let text = clean_transcript(&self.run_engine(&samples, audio_seconds)?);
        if text.is_empty() {
            return Err(VoiceError::NoWords);
        }
        Ok(Transcript { text, audio_seconds, elapsed: start.elapsed() })
    }
}

impl Transcriber {
    #[cfg(feature = "voice")]
    fn run_engine(&self, samples_16k: &[f32], speech_seconds: f32) -> Result<String, VoiceError> {
        self.engine.run(samples_16k, speech_seconds, &self.options)
    }

    #[cfg(not(feature = "voice"))]
    fn run_engine(&self, _samples_16k: &[f32], _speech_seconds: f32) -> Result<String, VoiceError> {
        Err(VoiceError::Disabled)
    }
}

/// Checks that the model file is there and starts like a ggml Whisper model, so that a missing
/// or wrong file gets a clear error rather than whisper.cpp's generic load failure.
#[cfg_attr(not(feature = "voice"), allow(dead_code))]
fn check_model_file(path: &Path) -> Result<(), VoiceError> {
    use std::io::Read;
    let mut file = match std::fs::File::open(path) {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(VoiceError::ModelMissing { path: path.to_path_buf() });
        }
        Err(e) => return Err(VoiceError::ModelInvalid { path: path.to_path_buf(), reason: e.to_string() }),
    };
    let mut magic = [0u8; 4];
    if file.read_exact(&mut magic).is_err() || u32::from_le_bytes(magic) != GGML_MAGIC {
        return Err(VoiceError::ModelInvalid {
            path: path.to_path_buf(),
            reason: "not a ggml Whisper model (scripts/convert_whisper_model.py writes one)".into(),
        });
    }
    Ok(())
}

/// Joins Whisper's segments into one line, drops its non-speech markers (`[BLANK_AUDIO]`,
/// `(music)`, `[ Silence ]`), which are not words the person said, and collapses the loops a
/// small Whisper model can fall into on a short request ("Stop. Stop. Stop. ...": see
/// [`collapse_repeats`]).
pub fn clean_transcript(raw: &str) -> String {
    let mut out = String::with_capacity(raw.len());
    let mut depth_square = 0usize;
    let mut depth_round = 0usize;
    for ch in raw.chars() {
        match ch {
            '[' => depth_square += 1,
            ']' => depth_square = depth_square.saturating_sub(1),
            '(' => depth_round += 1,
            ')' => depth_round = depth_round.saturating_sub(1),
            _ if depth_square == 0 && depth_round == 0 => out.push(ch),
            _ => {}
        }
    }
    let words: Vec<&str> = out.split_whitespace().collect();
    collapse_repeats(&words).join(" ")
}

/// Longest run of words (a phrase) that [`collapse_repeats`] looks for repeats of.
const MAX_REPEATED_PHRASE: usize = 24;

/// Replaces a phrase of up to `MAX_REPEATED_PHRASE` words said several times in a row by one
/// occurrence, comparing words without case and punctuation, and drops a cut-off repeat at the
/// end ("I want the cup. I want the cup. I want" -> "I want the cup."). Whisper's decoder, given
/// a short clip, sometimes repeats its last phrase until its token budget runs out; a person
/// repeating a command ("stop, stop!") loses nothing by the collapse.
pub fn collapse_repeats<'a>(words: &[&'a str]) -> Vec<&'a str> {
    let keys: Vec<String> = words
        .iter()
        .map(|w| w.chars().filter(|c| c.is_alphanumeric()).flat_map(char::to_lowercase).collect())
        .collect();
    let mut out = Vec::with_capacity(words.len());
    let mut i = 0;
    'words: while i < words.len() {
        for n in 1..=MAX_REPEATED_PHRASE {
            let unit = i..i + n;
            if i + 2 * n > words.len() || keys[unit.clone()] != keys[i + n..i + 2 * n] {
                continue;
            }
            let mut next = i + 2 * n;
            while next + n <= words.len() && keys[next..next + n] == keys[unit.clone()] {
                next += n;
            }
            // The last repeat may have been cut off by the token budget.
            let rest = &keys[next..];
            if !rest.is_empty() && rest.len() < n && keys[i..i + rest.len()] == *rest {
                next = words.len();
            }
            out.extend_from_slice(&words[unit]);
            i = next;
            continue 'words;
        }
        out.push(words[i]);
        i += 1;
    }
    out
}

#[cfg(feature = "voice")]
mod engine {
    //! The whisper.cpp side: one context, one decoding state behind a mutex.

    use std::path::Path;
    use std::sync::Mutex;

    use whisper_rs::{FullParams, SamplingStrategy, WhisperContext, WhisperContextParameters, WhisperState};

    use super::TranscriberOptions;
    use crate::voice::error::VoiceError;

    /// Encoder frames (20 ms each, 1500 in a full window) covering `samples` at 16 kHz plus a
    /// margin of one second, rounded up to a multiple of 64.
    pub(super) fn audio_context(samples: usize) -> i32 {
        let frames = samples.div_ceil(320) + 50;
        let rounded = frames.div_ceil(64) * 64;
        i32::try_from(rounded.min(1500)).unwrap_or(1500)
    }

    /// Token budget for `seconds` of speech: 6 a second plus 10.
    pub(super) fn max_tokens(seconds: f32) -> i32 {
        (seconds.clamp(0.0, 60.0) * 6.0).ceil() as i32 + 10
    }

    pub(super) struct Engine {
        state: Mutex<WhisperState>,
        // The state holds the model alive by itself; the context is kept to say so plainly.
        _context: WhisperContext,
    }

    impl Engine {
        pub(super) fn load(path: &Path) -> Result<Self, VoiceError> {
            let invalid = |reason: String| VoiceError::ModelInvalid { path: path.to_path_buf(), reason };
            // Route whisper.cpp's log lines away from stderr (they would drown the CLI's output
            // and the server's log); failures still come back as errors.
            whisper_rs::install_logging_hooks();
            let path_str = path.to_str().ok_or_else(|| invalid("the path is not valid UTF-8".into()))?;
            let mut params = WhisperContextParameters::default();
            params.use_gpu(false);
            let context = WhisperContext::new_with_params(path_str, params)
                .map_err(|e| invalid(format!("whisper.cpp could not load it ({e})")))?;
            let state = context.create_state().map_err(|e| invalid(format!("no decoding state ({e})")))?;
            Ok(Self { state: Mutex::new(state), _context: context })
        }

        pub(super) fn run(
            &self,
            samples: &[f32],
            speech_seconds: f32,
            options: &TranscriberOptions,
        ) -> Result<String, VoiceError> {
            let mut params = FullParams::new(SamplingStrategy::Greedy { best_of: 1 });
            params.set_n_threads(i32::try_from(options.threads.max(1)).unwrap_or(1));
            params.set_language(Some("en"));
            params.set_translate(false);
            params.set_no_context(true);
            params.set_no_timestamps(true);
            params.set_single_segment(true);
            params.set_suppress_blank(true);
            params.set_suppress_nst(true);
            params.set_temperature(0.0);
            params.set_temperature_inc(0.0);
            params.set_print_special(false);
            params.set_print_progress(false);
            params.set_print_realtime(false);
            params.set_print_timestamps(false);
            // Fast speech is about 5 tokens a second; the cap ends a decoder loop early.
            params.set_max_tokens(max_tokens(speech_seconds));
            if options.fit_audio_context {
                params.set_audio_ctx(audio_context(samples.len()));
            }
            if let Some(prompt) = options.initial_prompt.as_deref() {
                params.set_initial_prompt(prompt);
            }
            // A panic while holding the lock cannot leave the state half-used: `full` starts from
            // scratch every time, so a poisoned lock is taken over.
            let mut state = self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            state.full(params, samples).map_err(|e| VoiceError::Transcription(e.to_string()))?;
            let mut text = String::new();
            for segment in state.as_iter() {
                let piece = segment.to_str_lossy().map_err(|e| VoiceError::Transcription(e.to_string()))?;
                text.push_str(&piece);
                text.push(' ');
            }
            Ok(text)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_are_dropped_and_spaces_joined() {
        assert_eq!(clean_transcript(" Bring me the cup. [BLANK_AUDIO] "), "Bring me the cup.");
        assert_eq!(clean_transcript("[ Silence ]"), "");
        assert_eq!(clean_transcript(" (music)  Stop! "), "Stop!");
    }

    #[test]
    fn decoder_loops_are_collapsed() {
        assert_eq!(clean_transcript(" Stop Stop Stop Stop Stop"), "Stop");
        assert_eq!(clean_transcript(" Please stop. Please stop. Please stop. Please"), "Please stop.");
        assert_eq!(clean_transcript(" Yes, please. Please. Please. Please."), "Yes, please.");
        assert_eq!(
            clean_transcript(" I want the blue cup. I want the blue cup. I want the blue cup. I want"),
            "I want the blue cup."
        );
        assert_eq!(clean_transcript("Bring me the cup, please."), "Bring me the cup, please.");
        assert_eq!(clean_transcript("No, no, the red one."), "No, the red one.");
    }

    #[test]
    fn transcriber_can_be_shared_between_request_threads() {
        fn shared<T: Send + Sync>() {}
        shared::<Transcriber>();
    }

    #[test]
    fn prompt_lists_the_catalogue() {
        assert_eq!(
            vocabulary_prompt(&["water_bottle", "cup", "remote_control"]),
            "Bring me the water bottle, the cup or the remote control. Stop. Cancel."
        );
        assert_eq!(vocabulary_prompt(&["pen"]), "Bring me the pen. Stop. Cancel.");
        assert_eq!(vocabulary_prompt::<&str>(&[]), "Stop. Cancel.");
    }

    #[test]
    fn missing_model_is_a_clear_error() {
        let err = Transcriber::load(Path::new("/nonexistent/ggml-tiny.en.bin")).expect_err("no model");
        #[cfg(feature = "voice")]
        {
            assert!(matches!(err, VoiceError::ModelMissing { .. }), "{err:?}");
            assert!(err.to_string().contains("setup_voice.sh"));
        }
        #[cfg(not(feature = "voice"))]
        assert_eq!(err.to_string(), "built without voice support (enable the `voice` feature of handover-service)");
        assert_eq!(err.class(), super::super::error::VoiceErrorClass::Unavailable);
    }

    #[cfg(feature = "voice")]
    #[test]
    fn a_file_that_is_not_a_model_is_invalid() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("model.bin");
        std::fs::write(&path, b"not a model at all").expect("write");
        let err = Transcriber::load(&path).expect_err("not a model");
        assert!(matches!(err, VoiceError::ModelInvalid { .. }), "{err:?}");
    }
}
