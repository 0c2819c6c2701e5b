from tactilekit_pincer.plugin import Pincer

from tactilekit.testing import check_gripper


def test_pincer_conforms():
    check_gripper(Pincer())


def test_pincer_is_discovered(tactilekit_registry):
    entry = tactilekit_registry.get("gripper", "pincer")
    assert entry.provider.distribution == "tactilekit-pincer"
