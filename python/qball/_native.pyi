from typing import List, Optional, Tuple

COLUMNS: List[str]
PHASES: List[str]

class ConfigError(ValueError): ...
class MissionError(ValueError): ...

def fly_flight(
    mission_text: str,
    mission_format: str,
    controller: str,
    seed: int,
    overrides_json: str,
    base_config_toml: Optional[str] = ...,
    with_log: bool = ...,
) -> Tuple[str, bytes, int]: ...
def shipped_missions() -> List[Tuple[str, str]]: ...
def config_toml(overrides_json: str = ..., base_config_toml: Optional[str] = ...) -> str: ...
