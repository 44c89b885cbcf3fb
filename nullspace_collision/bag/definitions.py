# SPDX-License-Identifier: BSD-3-Clause
"""Message definitions as rosbags type stores: the bag's own for reading, Jazzy's for writing.

A bag decodes with the definition it carries (the MCAP Schema record), so it reads as it was
written even when its types differ from the installed ones; the types that definition refers
to but lacks are the Jazzy ones. Writing takes the text of rosbags' bundled ROS 2 Jazzy store,
the same on every machine and without a ROS installation.
"""

from __future__ import annotations

from functools import cache, lru_cache
from typing import Any

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ..exceptions import BagFormatError, InvalidValue

__all__ = ['bag_typestore', 'deserialize', 'jazzy_typestore', 'message_definition',
           'same_definition']


@cache
def jazzy_typestore() -> Typestore:
    """Return rosbags' type store of the ROS 2 Jazzy message types (built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


def message_definition(msgtype: str) -> str:
    """Return the ros2msg text of a Jazzy type with its dependencies (the MCAP convention).

    Raises:
        InvalidValue: the type is not one of the ROS 2 Jazzy types that rosbags knows.
    """
    if msgtype not in jazzy_typestore().fielddefs:
        raise InvalidValue('msgtype', repr(msgtype), 'a ROS 2 Jazzy message type known to '
                           'rosbags (pkg/msg/Type), or pass msgdef')
    return str(jazzy_typestore().generate_msgdef(msgtype, ros_version=2)[0])


@lru_cache(maxsize=256)
def bag_typestore(msgtype: str, encoding: str, data: bytes) -> Typestore:
    """Build a type store from a bag's definition of ``msgtype`` (empty: the Jazzy type).

    Args:
        msgtype: the type name, ``pkg/msg/Type``.
        encoding: the schema encoding, ``ros2msg`` or ``ros2idl``.
        data: the definition text (UTF-8).

    Raises:
        BagFormatError: the definition does not parse, or refers to a type that neither it
            nor the Jazzy store defines (the message says which).
    """
    jazzy = jazzy_typestore()
    if not data.strip() and msgtype in jazzy.fielddefs:
        return jazzy
    if not data.strip():
        raise BagFormatError(f'the bag holds no definition of {msgtype} and it is not a ROS 2 '
                             f'Jazzy type')
    if encoding not in ('ros2msg', 'ros2idl', 'omgidl'):
        raise BagFormatError(f'unsupported definition encoding {encoding!r} (expected ros2msg '
                             f'or ros2idl)')
    try:
        text = data.decode('utf-8')
        types = get_types_from_msg(text, msgtype) if encoding == 'ros2msg' else \
            get_types_from_idl(text)
    except Exception as err:  # rosbags' parser raises several kinds on bad text
        msg = f'the bag\'s {encoding} definition of {msgtype} does not parse: {err}'
        raise BagFormatError(msg) from err
    if msgtype not in types:
        raise BagFormatError(f'the bag\'s definition named {msgtype} does not define {msgtype}')
    store = get_typestore(Stores.EMPTY)
    store.fielddefs.update({k: v for k, v in jazzy.fielddefs.items() if k not in types})
    store.types.update({k: jazzy.types[k] for k in store.fielddefs})
    try:
        store.register(types)
        store.hash_rihs01(msgtype)  # walks every referenced type
    except KeyError as err:
        msg = f'the bag\'s definition of {msgtype} refers to unknown type {err.args[0]}'
        raise BagFormatError(msg) from err
    except Exception as err:
        raise BagFormatError(f'the bag\'s definition of {msgtype} is inconsistent: {err}') from err
    return store


def same_definition(store: Typestore, reference: Typestore, msgtype: str) -> bool:
    """Tell whether ``msgtype`` has the same fields, recursively, in both (rosbags' RIHS01)."""
    try:
        return bool(store.hash_rihs01(msgtype) == reference.hash_rihs01(msgtype))
    except KeyError:
        return False


def deserialize(store: Typestore, data: bytes, msgtype: str) -> Any:
    """Deserialize CDR into a rosbags message, tolerating trailing bytes.

    rosbags' ``Typestore.deserialize_cdr`` rejects a message with more than 3 bytes after its
    last field; ``rmw_serialize`` (``rclpy.serialization.serialize_message``) leaves the
    buffer at Fast-CDR's size *estimate*, so such bytes occur in real data. This calls the
    same generated deserializer without that check.

    Raises:
        BagFormatError: not CDR, or the bytes do not decode as ``msgtype``.
    """
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        header = bytes(data[:4]).hex() or 'missing'
        raise BagFormatError(f'not CDR (encapsulation header {header})')
    try:
        msgdef = store.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        return func(memoryview(data)[4:], 0, msgdef.cls, store)[0]
    except Exception as err:  # struct.error, IndexError, UnicodeDecodeError, ValueError...
        msg = f'does not decode as {msgtype} ({type(err).__name__}: {err})'
        raise BagFormatError(msg) from err
