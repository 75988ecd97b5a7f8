//! The state enums as SQLite TEXT values (the `sql` feature): bound and
//! read by their protocol spelling, so a row maps straight to its enum.

use super::state::{ConflictReason, JobStatus, KeyRole, TaskState};
use crate::reach::sampler::SamplerKind;
use crate::wire::Outcome;
use sqlx::encode::IsNull;
use sqlx::error::BoxDynError;
use sqlx::sqlite::{SqliteArgumentsBuffer, SqliteTypeInfo, SqliteValueRef};
use sqlx::{Decode, Encode, Sqlite, Type};

macro_rules! text_column {
    ($t:ty, $spelling:expr) => {
        impl Type<Sqlite> for $t {
            fn type_info() -> SqliteTypeInfo {
                <str as Type<Sqlite>>::type_info()
            }

            fn compatible(ty: &SqliteTypeInfo) -> bool {
                <&str as Type<Sqlite>>::compatible(ty)
            }
        }

        impl Encode<'_, Sqlite> for $t {
            fn encode_by_ref(
                &self,
                buf: &mut SqliteArgumentsBuffer,
            ) -> Result<IsNull, BoxDynError> {
                let spelling: fn($t) -> &'static str = $spelling;
                <&str as Encode<Sqlite>>::encode(spelling(*self), buf)
            }
        }

        impl<'r> Decode<'r, Sqlite> for $t {
            fn decode(value: SqliteValueRef<'r>) -> Result<Self, BoxDynError> {
                let spelling: fn($t) -> &'static str = $spelling;
                let text = <&str as Decode<Sqlite>>::decode(value)?;
                <$t>::ALL
                    .iter()
                    .copied()
                    .find(|v| spelling(*v) == text)
                    .ok_or_else(|| {
                        format!("unknown {} `{text}` in the database", stringify!($t)).into()
                    })
            }
        }
    };
}

text_column!(JobStatus, JobStatus::as_str);
text_column!(KeyRole, KeyRole::as_str);
text_column!(TaskState, TaskState::as_str);
text_column!(ConflictReason, ConflictReason::as_str);
text_column!(Outcome, |o| o.as_str());
text_column!(SamplerKind, SamplerKind::name);
