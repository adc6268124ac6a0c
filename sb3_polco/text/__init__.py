"""Constraint texts: tokenisation, the hashing encoder of the env's observation, vocabularies, the repair of unknown
words, and text sources."""

from sb3_polco.text.base import SPLITS, TextSource
from sb3_polco.text.repair import WordRepair
from sb3_polco.text.sources import (
    ENV_VAR,
    SOURCES,
    CrowdTextSource,
    TextDataError,
    describe_texts,
    load_constraint_file,
    make_text_source,
    require_data_dir,
    resolve_data_dir,
)
from sb3_polco.text.synthetic import SyntheticTextSource
from sb3_polco.text.tokenizer import (
    MISSION_LENGTH,
    N_BUCKETS,
    HashingTokenizer,
    Vocabulary,
    bucket_id,
    mission_tokens,
    stable_hash,
    tokenize,
)

__all__ = [
    "ENV_VAR",
    "MISSION_LENGTH",
    "N_BUCKETS",
    "SOURCES",
    "SPLITS",
    "CrowdTextSource",
    "HashingTokenizer",
    "SyntheticTextSource",
    "TextDataError",
    "TextSource",
    "Vocabulary",
    "WordRepair",
    "bucket_id",
    "describe_texts",
    "load_constraint_file",
    "make_text_source",
    "mission_tokens",
    "require_data_dir",
    "resolve_data_dir",
    "stable_hash",
    "tokenize",
]
