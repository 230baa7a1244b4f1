//! The application: every operation the REST and gRPC interfaces offer, with
//! its access rule, in one place, so both interfaces behave the same.
//!
//! Access (issue "Users and access"): a patient sees and rates only their own
//! tasks and edits their own preferences; caregivers see every task, act for
//! patients, and resume the robot; coordinators run studies and see their data
//! under participant codes; admins manage users and may do everything. Anyone
//! signed in may stop the robot.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::auth;
use crate::domain::{HandoverMode, PathChoice, RatingValues, Role, SpeedBandChoice};
use crate::error::{AppError, AppResult};
use crate::robot::{RobotStatus, RobotView, SharedArm};
use crate::store::Store;
use crate::store::preferences::{PlatformLocation, Preferences};
use crate::store::ratings::Rating;
use crate::store::tasks::{ItemSpec, NewTask, Task, TaskChange, TaskStatus};
use crate::store::users::User;
use crate::tasks::control::{Interrupt, TaskControl};
use crate::tasks::events::EventHub;
use crate::tasks::worker::StatusCell;
use crate::understanding::{self, Alias, Understanding, UnderstandingKind, UserDefaults};

/// The longest request text accepted, in characters.
pub const MAX_TEXT_CHARS: usize = 500;

/// The signed-in user of a request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Principal {
    /// Who.
    pub user: User,
    /// The token's stored hash (for logout).
    pub token_hash: String,
}

impl Principal {
    fn require(&self, roles: &[Role], what: &str) -> AppResult<()> {
        if roles.contains(&self.user.role) {
            Ok(())
        } else {
            Err(AppError::Forbidden(format!("a {} may not {what}", self.user.role.as_str())))
        }
    }

}

/// A new task, as the apps send it.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateTask {
    /// Free text ("bring me my pills"); or the fields below.
    #[serde(default)]
    pub text: Option<String>,
    /// Item class.
    #[serde(default)]
    pub item: Option<String>,
    /// Colour that tells it apart.
    #[serde(default)]
    pub color: Option<String>,
    /// Where it is.
    #[serde(default)]
    pub source: Option<String>,
    /// Override of the preference, once.
    #[serde(default)]
    pub mode: Option<HandoverMode>,
    /// Override of the preference, once.
    #[serde(default)]
    pub speed_band: Option<SpeedBandChoice>,
    /// Override of the preference, once.
    #[serde(default)]
    pub path: Option<PathChoice>,
    /// `normal` (default) or `high`.
    #[serde(default)]
    pub priority: Option<String>,
    /// For caregivers: whose task.
    #[serde(default)]
    pub patient_id: Option<i64>,
}

/// What an utterance (typed or spoken) led to.
#[derive(Debug, Clone, Serialize)]
pub struct UtteranceOutcome {
    /// What was understood.
    pub understanding: Understanding,
    /// `task_created`, `stopped`, `canceled`, `confirmed`, `corrected`, `needs_confirmation`, `not_understood`, `nothing_to_do`.
    pub action: &'static str,
    /// The task created, canceled, confirmed or corrected.
    pub task: Option<Task>,
}

/// An item the robot knows.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ItemEntry {
    /// Class name.
    pub class: String,
    /// Words.
    pub label: String,
}

/// A frequent item of a patient.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FrequentItem {
    /// Class name.
    pub class: String,
    /// Words.
    pub label: String,
    /// Times asked.
    pub count: i64,
}

/// The service's shared state.
pub struct App {
    /// The database.
    pub store: Store,
    /// Live events.
    pub hub: Arc<EventHub>,
    /// The worker's queue and mailbox.
    pub control: Arc<TaskControl>,
    /// The robot's status.
    pub status: StatusCell,
    /// The caregivers' view.
    pub view: Arc<Mutex<RobotView>>,
    /// The arm, for stopping it at once.
    pub arm: SharedArm,
    /// The platform's default location for new patients.
    pub default_platform: PlatformLocation,
    /// Items on offer in the frequent-items list when a patient has asked for few.
    pub default_items: Vec<String>,
    /// When the service started.
    pub started: Instant,
    /// Speech to text, when a model was loaded (thesis 8.5.2: patients asked to speak to the robot).
    pub voice: Option<Arc<crate::voice::Transcriber>>,
}

fn priority_value(priority: &str) -> i64 {
    if priority == "high" { 1 } else { 0 }
}

fn check_text(text: &str) -> AppResult<&str> {
    let trimmed = text.trim();
    if trimmed.is_empty() {
        return Err(AppError::BadRequest("the request text is empty".into()));
    }
    if trimmed.chars().count() > MAX_TEXT_CHARS {
        return Err(AppError::BadRequest(format!("the request text is longer than {MAX_TEXT_CHARS} characters")));
    }
    Ok(trimmed)
}

impl App {
    // ----- users -----

    /// Checks a password; returns a new token and the user.
    pub async fn login(&self, username: &str, password: &str) -> AppResult<(String, User)> {
        let found = self.store.user_with_hash(username).await?;
        // Verify against a dummy hash when the user is unknown, so timing does not tell.
        let (user, hash) = match found {
            Some(found) => found,
            None => {
                let _ = auth::verify_password(password, "$argon2id$v=19$m=19456,t=2,p=1$c29tZXNhbHQ$0000000000000000000000000000000000000000000");
                return Err(AppError::Unauthenticated("unknown username or wrong password".into()));
            }
        };
        if !auth::verify_password(password, &hash) {
            return Err(AppError::Unauthenticated("unknown username or wrong password".into()));
        }
        let token = auth::new_token();
        let expires = time::OffsetDateTime::now_utc() + auth::TOKEN_LIFETIME;
        let expires = expires.format(&time::format_description::well_known::Rfc3339).map_err(|e| AppError::Internal(e.to_string()))?;
        self.store.create_session(&auth::token_hash(&token), user.id, &expires).await?;
        Ok((token, user))
    }

    /// The principal of a bearer token.
    pub async fn authenticate(&self, token: Option<&str>) -> AppResult<Principal> {
        let token = token.ok_or_else(|| AppError::Unauthenticated("sign in first: no bearer token was sent".into()))?;
        let token_hash = auth::token_hash(token.trim());
        let user = self
            .store
            .session_user(&token_hash, &crate::store::now_text())
            .await?
            .ok_or_else(|| AppError::Unauthenticated("the token is invalid or has expired; sign in again".into()))?;
        Ok(Principal { user, token_hash })
    }

    /// Revokes the principal's token.
    pub async fn logout(&self, who: &Principal) -> AppResult<()> {
        Ok(self.store.revoke_session(&who.token_hash).await?)
    }

    /// Adds a user (admins only).
    pub async fn create_user(&self, who: &Principal, username: &str, password: &str, role: Role, display_name: &str) -> AppResult<User> {
        who.require(&[Role::Admin], "create users")?;
        self.add_user(username, password, role, display_name).await
    }

    /// Adds a user without an access check (the command line's first admin).
    pub async fn add_user(&self, username: &str, password: &str, role: Role, display_name: &str) -> AppResult<User> {
        let username = username.trim();
        if username.is_empty() || username.len() > 64 || !username.chars().all(|c| c.is_ascii_alphanumeric() || "._-@".contains(c)) {
            return Err(AppError::BadRequest("a username is 1-64 letters, digits or . _ - @".into()));
        }
        auth::check_new_password(password).map_err(AppError::BadRequest)?;
        let display_name = if display_name.trim().is_empty() { username } else { display_name.trim() };
        let hash = auth::hash_password(password).map_err(AppError::Internal)?;
        let user = self
            .store
            .create_user(username, &hash, role, display_name)
            .await?
            .ok_or_else(|| AppError::Conflict(format!("the username {username:?} is taken")))?;
        if role == Role::Patient {
            self.store.set_preferences(user.id, &Preferences::defaults(self.default_platform)).await?;
        }
        Ok(user)
    }

    /// Every user (admins).
    pub async fn users(&self, who: &Principal) -> AppResult<Vec<User>> {
        who.require(&[Role::Admin], "list users")?;
        Ok(self.store.users(None).await?)
    }

    /// The patients (staff and coordinators).
    pub async fn patients(&self, who: &Principal) -> AppResult<Vec<User>> {
        who.require(&[Role::Caregiver, Role::Coordinator, Role::Admin], "list patients")?;
        Ok(self.store.users(Some(Role::Patient)).await?)
    }

    async fn patient_for(&self, who: &Principal, patient_id: Option<i64>) -> AppResult<User> {
        match (who.user.role, patient_id) {
            (Role::Patient, None) => Ok(who.user.clone()),
            (Role::Patient, Some(id)) if id == who.user.id => Ok(who.user.clone()),
            (Role::Patient, Some(_)) => Err(AppError::Forbidden("a patient may act only for themself".into())),
            (Role::Caregiver | Role::Admin, Some(id)) => {
                let user = self.store.user(id).await?.ok_or_else(|| AppError::NotFound(format!("there is no patient {id}")))?;
                if user.role != Role::Patient {
                    return Err(AppError::BadRequest(format!("user {id} is not a patient")));
                }
                Ok(user)
            }
            (Role::Caregiver | Role::Admin, None) => Err(AppError::BadRequest("say which patient: patient_id is missing".into())),
            (Role::Coordinator, _) => Err(AppError::Forbidden("a coordinator may not act for patients".into())),
        }
    }

    // ----- understanding -----

    async fn defaults_and_aliases(&self, patient: &User) -> AppResult<(Preferences, Vec<Alias>)> {
        let preferences = self.store.preferences(patient.id).await?.unwrap_or_else(|| Preferences::defaults(self.default_platform));
        let aliases = preferences.aliases.iter().map(|a| Alias { phrase: a.phrase.clone(), item: a.item.clone() }).collect();
        Ok((preferences, aliases))
    }

    /// What `text` means for `patient_id` (or the patient themself), without starting anything.
    pub async fn understand(&self, who: &Principal, text: &str, patient_id: Option<i64>) -> AppResult<Understanding> {
        let text = check_text(text)?;
        let patient = self.patient_for(who, patient_id).await?;
        let (preferences, aliases) = self.defaults_and_aliases(&patient).await?;
        let defaults = UserDefaults { mode: preferences.mode, speed_band: preferences.speed_band, path: preferences.path };
        Ok(understanding::understand(text, &aliases, &defaults))
    }

    /// Acts on an utterance: a request books a task, "stop" stops the robot,
    /// "cancel" cancels the patient's task, "yes/got it" confirms, a correction
    /// fetches the right item. Voice requests come through here too.
    pub async fn utterance(&self, who: &Principal, text: &str, patient_id: Option<i64>) -> AppResult<UtteranceOutcome> {
        let understood = self.understand(who, text, patient_id).await?;
        let patient = self.patient_for(who, patient_id).await?;
        let active = self.store.tasks(Some(patient.id), None, 20).await?.into_iter().find(|t| !t.status.is_terminal());
        let outcome = |action, task| UtteranceOutcome { understanding: understood.clone(), action, task };
        match understood.kind {
            UnderstandingKind::Stop => {
                self.stop(who, Some(&format!("{} said \"{}\"", who.user.display_name, text.trim()))).await?;
                Ok(outcome("stopped", active))
            }
            UnderstandingKind::Cancel => match active {
                Some(task) => Ok(outcome("canceled", Some(self.cancel_task(who, task.id).await?))),
                None => Ok(outcome("nothing_to_do", None)),
            },
            UnderstandingKind::Confirm => match active {
                Some(task) => Ok(outcome("confirmed", Some(self.confirm_task(who, task.id).await?))),
                None => Ok(outcome("nothing_to_do", None)),
            },
            UnderstandingKind::Correction if understood.confident => match active {
                Some(task) => {
                    let item = understood.item.clone().ok_or_else(|| AppError::BadRequest("which item do you want instead?".into()))?;
                    let body = CreateTask { item: Some(item.class), color: item.color, ..CreateTask::default() };
                    Ok(outcome("corrected", Some(self.wrong_item(who, task.id, body).await?)))
                }
                None => self.book_from_understanding(who, &patient, &understood, text).await.map(|t| outcome("task_created", Some(t))),
            },
            UnderstandingKind::Request | UnderstandingKind::Correction if understood.confident && understood.item.is_some() => {
                self.book_from_understanding(who, &patient, &understood, text).await.map(|t| outcome("task_created", Some(t)))
            }
            UnderstandingKind::Request | UnderstandingKind::Correction => Ok(outcome("needs_confirmation", None)),
            UnderstandingKind::Unknown => Ok(outcome("not_understood", None)),
        }
    }

    async fn book_from_understanding(&self, who: &Principal, patient: &User, understood: &Understanding, text: &str) -> AppResult<Task> {
        let item = understood.item.clone().ok_or_else(|| AppError::BadRequest("no item was understood".into()))?;
        let body = CreateTask {
            item: Some(item.class),
            color: item.color,
            source: understood.source.clone(),
            mode: Some(understood.mode),
            speed_band: Some(understood.speed_band),
            path: Some(understood.path),
            ..CreateTask::default()
        };
        self.book(who, patient, body, Some(text.trim().to_string()), None).await
    }

    /// What a spoken request means (the phone app's voice button): WAV bytes
    /// become text, which is understood as typed text is ([`App::understand`]),
    /// with one side effect only: words that ask to stop stop the robot at once.
    /// Returns the transcript, the understanding and whether the robot was stopped.
    pub async fn spoken_understanding(&self, who: &Principal, wav: Vec<u8>, patient_id: Option<i64>) -> AppResult<(String, Understanding, bool)> {
        let text = self.transcribe(wav).await?;
        let understood = self.understand(who, &text, patient_id).await?;
        let stopped = understood.kind == UnderstandingKind::Stop;
        if stopped {
            self.stop(who, Some(&format!("{} said \"{}\"", who.user.display_name, text.trim()))).await?;
        }
        Ok((text, understood, stopped))
    }

    /// Acts on a spoken request: WAV bytes become text (whisper.cpp), which then
    /// goes through the same understanding, confirmation and stop paths as typed
    /// text ([`App::utterance`]). A transcript that asks to stop stops the robot.
    pub async fn spoken_utterance(&self, who: &Principal, wav: Vec<u8>, patient_id: Option<i64>) -> AppResult<(String, UtteranceOutcome)> {
        let text = self.transcribe(wav).await?;
        let outcome = self.utterance(who, &text, patient_id).await?;
        Ok((text, outcome))
    }

    /// WAV bytes to words, off the async threads; bad audio is the caller's
    /// error (400, or 413 when too large), no model is 503.
    async fn transcribe(&self, wav: Vec<u8>) -> AppResult<String> {
        let transcriber = self.voice.clone().ok_or_else(|| AppError::Unavailable("voice is not available on this server: no speech model is loaded".into()))?;
        let transcript = tokio::task::spawn_blocking(move || transcriber.transcribe_wav(&wav))
            .await
            .map_err(|e| AppError::Internal(e.to_string()))?
            .map_err(|e| match e.class() {
                crate::voice::VoiceErrorClass::BadAudio if e.to_string().contains("larger than") => AppError::PayloadTooLarge(e.to_string()),
                crate::voice::VoiceErrorClass::BadAudio => AppError::BadRequest(e.to_string()),
                crate::voice::VoiceErrorClass::Unavailable => AppError::Unavailable(e.to_string()),
                crate::voice::VoiceErrorClass::Internal => AppError::Internal(e.to_string()),
            })?;
        let text = transcript.text.trim().to_string();
        if text.is_empty() {
            return Err(AppError::BadRequest("no words were heard in the recording".into()));
        }
        Ok(text)
    }

    // ----- tasks -----

    /// Books a task from words or fields.
    pub async fn create_task(&self, who: &Principal, body: CreateTask) -> AppResult<Task> {
        let patient = self.patient_for(who, body.patient_id).await?;
        if let Some(text) = body.text.clone() {
            if body.item.is_some() {
                return Err(AppError::BadRequest("send either text or item, not both".into()));
            }
            let understood = self.understand(who, &text, body.patient_id).await?;
            let usable = matches!(understood.kind, UnderstandingKind::Request | UnderstandingKind::Correction) && understood.item.is_some();
            if !usable || !understood.confident {
                let message = if usable || !understood.candidates.is_empty() {
                    format!("Please confirm: {}", understood.summary)
                } else {
                    understood.summary.clone()
                };
                let understanding = serde_json::to_value(&understood).map_err(|e| AppError::Internal(e.to_string()))?;
                return Err(AppError::NeedsConfirmation { message, understanding });
            }
            let mut fields = CreateTask {
                mode: body.mode.or(Some(understood.mode)),
                speed_band: body.speed_band.or(Some(understood.speed_band)),
                path: body.path.or(Some(understood.path)),
                priority: body.priority.clone(),
                source: body.source.clone().or(understood.source.clone()),
                ..CreateTask::default()
            };
            if let Some(item) = understood.item {
                fields.item = Some(item.class);
                fields.color = item.color;
            }
            return self.book(who, &patient, fields, Some(text.trim().to_string()), None).await;
        }
        self.book(who, &patient, body, None, None).await
    }

    async fn book(&self, who: &Principal, patient: &User, body: CreateTask, text: Option<String>, replaces: Option<i64>) -> AppResult<Task> {
        let task = self.book_unqueued(who, patient, body, text, replaces).await?;
        self.control.enqueue(task.id, if replaces.is_some() { 1 } else { priority_value(task.priority.as_str()) });
        Ok(task)
    }

    /// Books a task (committed and announced) without handing it to the worker yet.
    async fn book_unqueued(&self, who: &Principal, patient: &User, body: CreateTask, text: Option<String>, replaces: Option<i64>) -> AppResult<Task> {
        let class = body.item.clone().ok_or_else(|| AppError::BadRequest("say what to fetch: text or item is required".into()))?;
        if handover_core::shape_family::ShapeFamily::of_class(&class).is_none() {
            return Err(AppError::BadRequest(format!("unknown item {class:?}; GET /api/v1/items lists what the robot can fetch")));
        }
        let color = body.color.map(|c| c.trim().to_lowercase()).filter(|c| !c.is_empty());
        if let Some(c) = &color
            && (c.len() > 20 || !c.chars().all(|ch| ch.is_ascii_alphabetic()))
        {
            return Err(AppError::BadRequest(format!("{c:?} is not a colour name")));
        }
        let source = body.source.map(|s| s.trim().to_string()).filter(|s| !s.is_empty());
        if source.as_ref().is_some_and(|s| s.chars().count() > 100) {
            return Err(AppError::BadRequest("the place is longer than 100 characters".into()));
        }
        let priority = match body.priority.as_deref() {
            None | Some("normal") => 0,
            Some("high") => 1,
            Some(other) => return Err(AppError::BadRequest(format!("priority must be normal or high, not {other:?}"))),
        };
        let (preferences, _) = self.defaults_and_aliases(patient).await?;
        let mut new = NewTask {
            patient_id: patient.id,
            requested_by: who.user.id,
            request_text: text,
            item: ItemSpec { label: understanding::item_label(&class), class, color },
            source,
            mode: body.mode.unwrap_or(preferences.mode),
            speed_band: body.speed_band.unwrap_or(preferences.speed_band),
            path: body.path.unwrap_or(preferences.path),
            priority: if replaces.is_some() { 1 } else { priority },
            replaces_task_id: replaces,
        };
        // A study participant's next condition overrides the settings (thesis Study 5).
        let trial = self.store.next_study_condition(patient.id).await?;
        if let Some((_, condition)) = &trial {
            new.mode = condition.mode;
            new.speed_band = condition.speed_band;
            new.path = condition.path;
        }
        let what = match &new.item.color {
            Some(c) => format!("{c} {}", new.item.label),
            None => new.item.label.clone(),
        };
        let from = new.source.as_deref().map(|s| format!(" from the {s}")).unwrap_or_default();
        let to = match new.mode {
            HandoverMode::Platform => "to the platform",
            HandoverMode::Direct => "into the hand",
        };
        let mut message = format!("Queued: {what}{from}, {to}, at {}.", new.speed_band);
        if let Some(old) = replaces {
            message.push_str(&format!(" This fetches the right item after task {old}."));
        }
        let task = self.store.insert_task(&new, &message).await?;
        if let Some((condition_id, _)) = trial {
            self.store.link_condition_task(condition_id, task.id).await?;
        }
        self.hub.publish("task", Some(task.patient_id), &task);
        Ok(task)
    }

    async fn visible_task(&self, who: &Principal, id: i64) -> AppResult<Task> {
        let task = self.store.task(id).await?.ok_or_else(|| AppError::NotFound(format!("there is no task {id}")))?;
        match who.user.role {
            Role::Patient if task.patient_id != who.user.id => Err(AppError::Forbidden("this is another patient's task".into())),
            Role::Coordinator => Err(AppError::Forbidden("coordinators see tasks only as study trials".into())),
            _ => Ok(task),
        }
    }

    /// Tasks, newest first (patients: their own).
    pub async fn tasks(&self, who: &Principal, status: Option<TaskStatus>, limit: Option<i64>) -> AppResult<Vec<Task>> {
        who.require(&[Role::Patient, Role::Caregiver, Role::Admin], "list tasks")?;
        let limit = limit.unwrap_or(50);
        if !(1..=500).contains(&limit) {
            return Err(AppError::BadRequest("limit must be from 1 to 500".into()));
        }
        let patient = (who.user.role == Role::Patient).then_some(who.user.id);
        Ok(self.store.tasks(patient, status, limit).await?)
    }

    /// One task.
    pub async fn task(&self, who: &Principal, id: i64) -> AppResult<Task> {
        self.visible_task(who, id).await
    }

    /// Cancels a queued task at once, or asks the worker to end the running one.
    pub async fn cancel_task(&self, who: &Principal, id: i64) -> AppResult<Task> {
        let task = self.visible_task(who, id).await?;
        if task.status.is_terminal() {
            return Err(AppError::Conflict(format!("task {id} has already ended ({})", crate::store::preferences::spelling(&task.status))));
        }
        if self.control.remove_queued(id) {
            let change = TaskChange {
                status: Some(TaskStatus::Canceled),
                failure: Some(format!("Canceled by {}.", who.user.display_name)),
                event: Some(("canceled".into(), format!("Canceled by {} before it started.", who.user.display_name))),
                ..TaskChange::default()
            };
            let task = self.store.change_task(id, &change).await?;
            self.hub.publish("task", Some(task.patient_id), &task);
            return Ok(task);
        }
        self.control.interrupt(id, Interrupt::Cancel { by: who.user.display_name.clone() });
        Ok(task)
    }

    /// The patient has the item: ends the await-confirmation phase.
    pub async fn confirm_task(&self, who: &Principal, id: i64) -> AppResult<Task> {
        let task = self.visible_task(who, id).await?;
        if task.phase != Some(crate::store::tasks::Phase::AwaitConfirmation) {
            return Err(AppError::Conflict(format!("task {id} is not waiting for confirmation")));
        }
        self.control.interrupt(id, Interrupt::Confirm);
        Ok(task)
    }

    /// "That's the wrong one": books the right item at high priority and tells the worker to put the wrong one back first.
    pub async fn wrong_item(&self, who: &Principal, id: i64, body: CreateTask) -> AppResult<Task> {
        let task = self.visible_task(who, id).await?;
        if task.status != TaskStatus::Underway {
            return Err(AppError::Conflict(format!("task {id} is not underway; ask for the item as a new request")));
        }
        let patient = self.store.user(task.patient_id).await?.ok_or_else(|| AppError::NotFound("the task's patient is gone".into()))?;
        let mut fields = body;
        if let Some(text) = fields.text.take() {
            let understood = self.understand(who, &text, Some(task.patient_id).filter(|_| who.user.role != Role::Patient)).await?;
            match understood.item {
                Some(item) if understood.confident => {
                    fields.item = Some(item.class);
                    fields.color = item.color;
                }
                _ => {
                    let understanding = serde_json::to_value(&understood).map_err(|e| AppError::Internal(e.to_string()))?;
                    return Err(AppError::NeedsConfirmation { message: format!("Please confirm: {}", understood.summary), understanding });
                }
            }
        }
        if fields.item.is_none() {
            fields.item = Some(task.item.class.clone());
        }
        let replacement = CreateTask {
            source: fields.source.clone().or(task.source.clone()),
            mode: Some(task.mode),
            speed_band: Some(task.speed_band),
            path: Some(task.path),
            ..fields
        };
        // The worker hears of the correction before the replacement is queued, so
        // it puts the wrong item back instead of taking the queue as a sign the item was received.
        let new_task = self.book_unqueued(who, &patient, replacement, None, Some(id)).await?;
        self.control.interrupt(id, Interrupt::WrongItem { replacement: new_task.id });
        self.control.enqueue(new_task.id, 1);
        Ok(new_task)
    }

    /// Rates a completed task (its patient, once).
    pub async fn rate_task(&self, who: &Principal, id: i64, values: RatingValues) -> AppResult<Rating> {
        who.require(&[Role::Patient], "rate tasks (only the patient who received the item rates it)")?;
        let task = self.visible_task(who, id).await?;
        values.validate().map_err(AppError::BadRequest)?;
        if task.status != TaskStatus::Completed {
            return Err(AppError::Conflict(format!("only completed tasks can be rated; task {id} is {}", crate::store::preferences::spelling(&task.status))));
        }
        let rating = self.store.insert_rating(id, task.patient_id, &values).await?.ok_or_else(|| AppError::Conflict(format!("task {id} is already rated")))?;
        if let Some(task) = self.store.task(id).await? {
            self.hub.publish("task", Some(task.patient_id), &task);
        }
        Ok(rating)
    }

    /// A task's rating.
    pub async fn rating(&self, who: &Principal, id: i64) -> AppResult<Rating> {
        self.visible_task(who, id).await?;
        self.store.rating(id).await?.ok_or_else(|| AppError::NotFound(format!("task {id} has no rating yet")))
    }

    // ----- robot -----

    /// The robot's status, with the TCP position read from the arm now.
    pub fn robot(&self) -> RobotStatus {
        let mut status = self.status.get();
        if let Ok(pose) = self.arm.tool_pose() {
            status.tcp_position_m = pose.translation.vector.into();
        }
        status
    }

    /// Halts the arm at once and blocks motion until a caregiver resumes.
    pub async fn stop(&self, who: &Principal, reason: Option<&str>) -> AppResult<RobotStatus> {
        // The arm first: nothing may delay it but naming the reason, which the
        // worker reads from the flag when it ends the task.
        let reason = reason.map(str::trim).filter(|r| !r.is_empty()).map(|r| r.chars().take(200).collect::<String>());
        let reason = reason.unwrap_or_else(|| format!("stop pressed by {}", who.user.display_name));
        let arm_answer = self.arm.emergency_stop(&reason);
        self.store.set_robot_stop(true, Some(&reason), Some(who.user.id)).await?;
        let status = self.status.update(|s| {
            s.stopped = true;
            s.stop_reason = Some(reason.clone());
            s.stopped_by = Some(who.user.display_name.clone());
        });
        self.hub.publish("robot", None, &status);
        if let Err(e) = arm_answer {
            return Err(AppError::Internal(format!("the stop flag is set, but the arm reported: {e}")));
        }
        Ok(status)
    }

    /// Lets the robot move again (caregivers, admins).
    pub async fn resume(&self, who: &Principal) -> AppResult<RobotStatus> {
        who.require(&[Role::Caregiver, Role::Admin], "resume the robot")?;
        self.store.set_robot_stop(false, None, None).await?;
        self.arm.stop_flag().resume();
        let status = self.status.update(|s| {
            s.stopped = false;
            s.stop_reason = None;
            s.stopped_by = None;
        });
        self.hub.publish("robot", None, &status);
        self.control.wake();
        Ok(status)
    }

    /// The caregivers' view of the robot (staff only).
    pub fn robot_view(&self, who: &Principal) -> AppResult<RobotView> {
        who.require(&[Role::Caregiver, Role::Admin], "see the robot's camera")?;
        Ok(self.view.lock().unwrap_or_else(|p| p.into_inner()).clone())
    }

    // ----- preferences -----

    async fn preference_owner(&self, who: &Principal, patient_id: i64) -> AppResult<()> {
        match who.user.role {
            Role::Patient if who.user.id == patient_id => Ok(()),
            Role::Caregiver | Role::Admin => match self.store.user(patient_id).await? {
                Some(user) if user.role == Role::Patient => Ok(()),
                Some(_) => Err(AppError::BadRequest(format!("user {patient_id} is not a patient"))),
                None => Err(AppError::NotFound(format!("there is no patient {patient_id}"))),
            },
            _ => Err(AppError::Forbidden("these are another person's preferences".into())),
        }
    }

    /// A patient's preferences (defaults when never set).
    pub async fn preferences(&self, who: &Principal, patient_id: i64) -> AppResult<Preferences> {
        self.preference_owner(who, patient_id).await?;
        Ok(self.store.preferences(patient_id).await?.unwrap_or_else(|| Preferences::defaults(self.default_platform)))
    }

    /// Replaces a patient's preferences.
    pub async fn set_preferences(&self, who: &Principal, patient_id: i64, preferences: Preferences) -> AppResult<Preferences> {
        self.preference_owner(who, patient_id).await?;
        let p = &preferences.platform;
        if !(p.x_m.is_finite() && p.y_m.is_finite() && p.x_m.abs() <= 0.75 && p.y_m.abs() <= 0.75) {
            return Err(AppError::BadRequest("the platform must be within 0.75 m of the robot's base in x and y".into()));
        }
        if preferences.aliases.len() > 50 {
            return Err(AppError::BadRequest("at most 50 aliases".into()));
        }
        for alias in &preferences.aliases {
            let phrase = alias.phrase.trim();
            if phrase.is_empty() || phrase.chars().count() > 60 {
                return Err(AppError::BadRequest("an alias phrase is 1-60 characters".into()));
            }
            if handover_core::shape_family::ShapeFamily::of_class(&alias.item).is_none() {
                return Err(AppError::BadRequest(format!("alias {phrase:?} names an unknown item {:?}", alias.item)));
            }
        }
        self.store.set_preferences(patient_id, &preferences).await?;
        self.preferences(who, patient_id).await
    }

    /// The items a patient asks for most, padded with the default items.
    pub async fn frequent_items(&self, who: &Principal, patient_id: i64) -> AppResult<Vec<FrequentItem>> {
        self.preference_owner(who, patient_id).await?;
        let mut items: Vec<FrequentItem> = self
            .store
            .item_counts(patient_id)
            .await?
            .into_iter()
            .map(|(class, count)| FrequentItem { label: understanding::item_label(&class), class, count })
            .collect();
        for class in &self.default_items {
            if items.len() >= 6 {
                break;
            }
            if !items.iter().any(|i| &i.class == class) {
                items.push(FrequentItem { class: class.clone(), label: understanding::item_label(class), count: 0 });
            }
        }
        Ok(items)
    }

    /// Every item the robot knows.
    pub fn items(&self) -> Vec<ItemEntry> {
        understanding::known_items().into_iter().map(|i| ItemEntry { class: i.class, label: i.label }).collect()
    }

    /// Recovers from a restart: tasks that were underway are failed as
    /// interrupted and the robot is kept stopped until a caregiver resumes;
    /// queued tasks go back into the queue.
    pub async fn recover(&self) -> AppResult<Vec<i64>> {
        let stored = self.store.robot_stop().await?;
        let mut interrupted = Vec::new();
        for (id, _) in self.store.task_ids_with_status(TaskStatus::Underway).await? {
            let task = self.store.task(id).await?;
            let phase = task.as_ref().and_then(|t| t.phase).map(|p| crate::store::preferences::spelling(&p).replace('_', " "));
            let during = phase.map(|p| format!(" during the {p} phase")).unwrap_or_default();
            let message = format!("Interrupted: the robot service restarted{during}. The arm was stopped; a caregiver must check it and resume.");
            let mut updates = Vec::new();
            if let Some(t) = &task {
                for p in &t.phases {
                    if !matches!(p.status, crate::store::tasks::PhaseStatus::Completed) {
                        updates.push((p.name, crate::store::tasks::PhaseStatus::Skipped));
                    }
                }
            }
            let change = TaskChange {
                status: Some(TaskStatus::Failed),
                phase: Some(None),
                phase_updates: updates,
                failure: Some(message.clone()),
                event: Some(("interrupted".into(), message)),
                ..TaskChange::default()
            };
            self.store.change_task(id, &change).await?;
            interrupted.push(id);
        }
        let stopped = if let Some(id) = interrupted.last() {
            let reason = format!("the service restarted while task {id} was underway");
            self.store.set_robot_stop(true, Some(&reason), None).await?;
            Some(reason)
        } else {
            stored.stopped.then(|| stored.reason.clone().unwrap_or_else(|| "stopped before the restart".into()))
        };
        if let Some(reason) = stopped {
            let _ = self.arm.emergency_stop(&reason);
            self.status.update(|s| {
                s.stopped = true;
                s.stop_reason = Some(reason);
            });
        }
        for (id, priority) in self.store.task_ids_with_status(TaskStatus::Queued).await? {
            self.control.enqueue(id, priority);
        }
        Ok(interrupted)
    }
}

/// A participant to enrol.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewParticipant {
    /// The patient.
    pub patient_id: i64,
    /// The conditions they experience, in order.
    pub conditions: Vec<crate::studies::Condition>,
}

impl App {
    // ----- studies (coordinators, admins) -----

    fn coordinator(who: &Principal) -> AppResult<()> {
        who.require(&[Role::Coordinator, Role::Admin], "run studies")
    }

    /// A new study.
    pub async fn create_study(&self, who: &Principal, name: &str, description: &str) -> AppResult<crate::studies::StudyInfo> {
        Self::coordinator(who)?;
        let name = name.trim();
        if name.is_empty() || name.chars().count() > 200 {
            return Err(AppError::BadRequest("a study name is 1-200 characters".into()));
        }
        if description.chars().count() > 5000 {
            return Err(AppError::BadRequest("the description is longer than 5000 characters".into()));
        }
        Ok(self.store.create_study(name, description.trim(), who.user.id).await?)
    }

    /// Every study.
    pub async fn studies(&self, who: &Principal) -> AppResult<Vec<crate::studies::StudyInfo>> {
        Self::coordinator(who)?;
        Ok(self.store.studies().await?)
    }

    /// A study with its participants' progress.
    pub async fn study(&self, who: &Principal, id: i64) -> AppResult<crate::store::studies::StudyOverview> {
        Self::coordinator(who)?;
        self.store.study_overview(id).await?.ok_or_else(|| AppError::NotFound(format!("there is no study {id}")))
    }

    /// Enrols a patient; returns their progress entry with the new code.
    pub async fn add_participant(&self, who: &Principal, study_id: i64, body: NewParticipant) -> AppResult<crate::store::studies::ParticipantProgress> {
        Self::coordinator(who)?;
        self.store.study(study_id).await?.ok_or_else(|| AppError::NotFound(format!("there is no study {study_id}")))?;
        match self.store.user(body.patient_id).await? {
            Some(u) if u.role == Role::Patient => {}
            Some(_) => return Err(AppError::BadRequest(format!("user {} is not a patient", body.patient_id))),
            None => return Err(AppError::NotFound(format!("there is no patient {}", body.patient_id))),
        }
        if body.conditions.is_empty() || body.conditions.len() > 50 {
            return Err(AppError::BadRequest("a participant needs 1 to 50 conditions".into()));
        }
        let code = self
            .store
            .add_participant(study_id, body.patient_id, &body.conditions)
            .await?
            .ok_or_else(|| AppError::Conflict("this patient is already a participant of the study".into()))?;
        let overview = self.study(who, study_id).await?;
        overview.participants.into_iter().find(|p| p.code == code).ok_or_else(|| AppError::Internal("the new participant vanished".into()))
    }

    /// Stores a participant's end-of-study questionnaire (the coordinator, or the participant themself).
    pub async fn submit_questionnaire(&self, who: &Principal, study_id: i64, code: &str, answers: crate::domain::Questionnaire) -> AppResult<()> {
        let (participant_id, patient_id) =
            self.store.participant(study_id, code).await?.ok_or_else(|| AppError::NotFound(format!("study {study_id} has no participant {code}")))?;
        let allowed = matches!(who.user.role, Role::Coordinator | Role::Admin) || (who.user.role == Role::Patient && who.user.id == patient_id);
        if !allowed {
            return Err(AppError::Forbidden("only the participant or a coordinator may answer the questionnaire".into()));
        }
        answers.validate().map_err(AppError::BadRequest)?;
        Ok(self.store.set_questionnaire(participant_id, &answers).await?)
    }

    /// The study's data for the exports.
    pub async fn study_data(&self, who: &Principal, id: i64) -> AppResult<crate::studies::StudyData> {
        Self::coordinator(who)?;
        self.store.study_data(id).await?.ok_or_else(|| AppError::NotFound(format!("there is no study {id}")))
    }
}
